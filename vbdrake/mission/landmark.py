"""The mission's landmark in the scene: a pillar with a marker on each face
(:class:`~vbdrake.mission.config.Pillar`), as collision geometry the robot cannot walk
through and as what the cameras and Meshcat see."""

from pydrake.geometry import Box, GeometryInstance, IllustrationProperties, PerceptionProperties, Rgba
from pydrake.math import RigidTransform, RotationMatrix

from vbdrake.mission.config import Pillar
from vbdrake.servo.features import add_poster

PILLAR_GREY = Rgba(0.55, 0.55, 0.6, 1.0)


def add_pillar(plant, scene_graph, pillar: Pillar, name: str = "landmark") -> None:
    """Register the pillar (``plant``'s world body: collision; ``scene_graph``: its core box
    and the four marker faces, :func:`~vbdrake.servo.features.add_poster`) before the plant
    is finalized. ``plant`` may be None (a scene of cameras only)."""
    X_WP = RigidTransform(RotationMatrix.MakeZRotation(pillar.yaw),
                          [pillar.center[0], pillar.center[1], 0.5 * pillar.height])
    box = Box(pillar.width, pillar.width, pillar.height)
    if plant is not None:
        from pydrake.multibody.plant import CoulombFriction

        plant.RegisterCollisionGeometry(plant.world_body(), X_WP, box, f"{name}_collision",
                                        CoulombFriction(1.0, 1.0))
    source = scene_graph.RegisterSource(name)
    core = GeometryInstance(X_WP, box, f"{name}_core")
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse", PILLAR_GREY)
    core.set_perception_properties(perception)
    illustration = IllustrationProperties()
    illustration.AddProperty("phong", "diffuse", PILLAR_GREY)
    core.set_illustration_properties(illustration)
    scene_graph.RegisterAnchoredGeometry(source, core)
    for face in pillar.faces():
        add_poster(scene_graph, face, source=source, name=f"{name}_face_{face.marker_id}")
