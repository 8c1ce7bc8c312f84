"""Into navigation stacks: frame sources, output records, ROS 2 bags, MAVLink, batch runs.

* :mod:`.frames` — what a stream is made of (files in natural order, videos with their
  timestamps, one :class:`FrameInput` per input frame, bad ones included);
* :mod:`.stream` — :class:`StreamLocator`: a frame to its record, the one loop body of
  every path;
* :mod:`.records`, :mod:`.schema` — the output records and their JSON Schema
  (``docs/output.schema.json``);
* :mod:`.poses`, :mod:`.conventions` — pose algebra, extrinsics, and every ENU/NED,
  heading/aviation and covariance conversion in one place;
* :mod:`.ros` (extra ``ros``), :mod:`.mavlink` (extra ``mavlink``), :mod:`.batch` (extra
  ``batch``) — imported only when used; a missing extra is a one-line error naming it.
"""

from .frames import FrameInput, frame_source, natural_key
from .poses import Extrinsics
from .records import error_record, result_record
from .stream import StreamLocator

__all__ = ["Extrinsics", "FrameInput", "StreamLocator", "error_record", "frame_source", "natural_key",
           "result_record"]
