"""Names of the station's render engines.

The RealSense renders the whole scene. The GelSight's gel probe renders only what the gel can touch
(structure and table): the arm and the sensor's own housing, which lie between the probe and the
pad, accept the scene renderer only."""

SCENE_RENDERER = "scene"
GEL_PROBE_RENDERER = "gelsight_gel_probe"
