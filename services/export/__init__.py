"""A plan in the formats ground control stations read: QGroundControl ``.plan``, ``QGC WPL
110`` waypoints, and GeoJSON (Cockpit's map overlay). All need the mission's WGS84 origin."""

EXPORT_FORMATS = ("qgc-plan", "waypoints", "geojson")
