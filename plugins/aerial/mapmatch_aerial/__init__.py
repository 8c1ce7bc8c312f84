"""mapmatch plugin: locate an aircraft camera on a georeferenced orthophoto."""
