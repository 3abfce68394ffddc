"""Scenario configuration of the reconstruction experiments (thesis ch. 6): the scenes, the
stereo matcher, the TSDF; no Drake import."""

import dataclasses as dc
import math

SCENES = ("floor-objects", "stairs")
MATCHERS = ("bm", "sgbm", "sgbm3way")


@dc.dataclass
class SceneObject:
    """A box resting on the floor or on a step: a book (thin) or a box, thesis Fig. 6.3.

    ``position`` = (x, y) of its centre in world, ``z`` the height of its bottom face,
    ``size`` = (length along its x, width, height), ``yaw_deg`` about the vertical,
    ``texture`` a PNG name in ``models/scenes`` (without ``.png``).
    """

    position: list[float] = dc.field(default_factory=lambda: [1.5, 0.0])
    z: float = 0.0
    size: list[float] = dc.field(default_factory=lambda: [0.25, 0.18, 0.04])
    yaw_deg: float = 0.0
    texture: str = "book_a"


@dc.dataclass
class StairsConfig:
    """Straight stairs along +x: ``count`` steps of ``rise`` x ``run``, the first riser at
    x = ``start`` (m, world), centred on y = 0, ``width`` wide (thesis Fig. 6.4)."""

    count: int = 3
    rise: float = 0.10
    run: float = 0.30
    start: float = 2.6
    width: float = 1.4
    top_run: float = 0.0  # m, length of the top tread (a landing to walk on); 0: ``run``


@dc.dataclass
class ReconstructionConfig:
    """The stereo head and the TSDF of the ground reconstruction (ch. 6); the scene it sees is
    the scenario's (:class:`vbdrake.scenario.schema.Scene`)."""

    travel: float = 2.0  # m the camera moves forward while reconstructing

    # The stereo head is the robot's (the one camera model, vbdrake.parameters.CameraParameters:
    # intrinsics, baseline, pitch, mount; robot.camera in a scenario): two RgbdSensors rectified
    # by construction (same orientation, the right one B along the image x axis).
    camera_period: float = 0.1  # s between stereo frames
    # Camera noise (thesis ch. 1: a walking robot's images are poor): Gaussian noise of
    # ``noise_sigma`` grey levels per image and a vertical motion blur of ``motion_blur_px``.
    camera_noise: bool = False
    noise_sigma: float = 2.0
    motion_blur_px: float = 3.0

    # Stereo matching (REFERENCE.md section 4: StereoBM is the most accurate and fastest on
    # these renders; with noise a larger block).
    matcher: str = "bm"  # bm | sgbm | sgbm3way
    block_size: int = 9
    noisy_block_size: int = 15  # used instead of block_size when camera_noise is on
    min_disparity: int = 16
    num_disparities: int = 96  # multiple of 16
    max_depth: float = 3.0  # m, farther stereo depth is dropped before fusion
    depth_edge_jump: float = 0.03  # m, pixels at a larger 3x3 depth jump are dropped

    # KinectFusion (REFERENCE.md section 4 has the KinFu defaults).
    voxel_size: float = 0.008  # m
    truncation: float = 0.03  # m, mu
    max_weight: float = 200.0  # cap of the fused weight (sum of cos(theta)/D, 1/m)
    bilateral_sigma_depth: float = 0.03  # m
    bilateral_sigma_px: float = 4.5
    bilateral_diameter: int = 7
    icp_iterations: list[int] = dc.field(default_factory=lambda: [4, 5, 10])  # coarse to fine
    # The finest pyramid level that ICP uses and the raycast renders (0: 640x480, 1: 320x240).
    # Measured on the recorded floor walk at 5 Hz: level 0 raycast 100 ms, ICP 95 ms, ATE
    # 4.9 mm; level 1 raycast 22 ms, ICP 26 ms, ATE 5.5 mm. Fusion always uses 640x480.
    track_level: int = 1
    icp_distance: float = 0.10  # m, correspondence rejection
    icp_angle_deg: float = 20.0
    min_valid_fraction: float = 0.02  # a frame with less valid depth is rejected
    volume_margin: float = 0.15  # m around the scene's bounding box of the ground ahead

    # Evaluation and outputs.
    roi_distance: float = 2.0  # m from the camera: the region of interest of the metrics
    completeness_tolerance: float = 0.02  # m
    min_fused_weight: float = 3.0  # voxels with less weight are not part of the surface
    heightmap_cell: float = 0.02  # m
    record_frames: bool = False  # keep the stereo pairs (for the benchmark)

    def validate(self) -> None:
        if self.matcher not in MATCHERS:
            raise ValueError(f"matcher must be one of {MATCHERS}, got {self.matcher!r}")
        for name in ("travel", "camera_period",
                     "voxel_size", "truncation", "max_weight", "max_depth", "roi_distance",
                     "heightmap_cell", "completeness_tolerance"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        if self.num_disparities <= 0 or self.num_disparities % 16:
            raise ValueError(f"num_disparities must be a positive multiple of 16, "
                             f"got {self.num_disparities}")
        for name in ("block_size", "noisy_block_size"):
            v = getattr(self, name)
            if v < 3 or v % 2 == 0:
                raise ValueError(f"{name} must be odd and >= 3, got {v}")
        if self.truncation < 2 * self.voxel_size:
            raise ValueError(f"truncation {self.truncation} must be at least two "
                             f"voxels ({2 * self.voxel_size})")
        if self.track_level not in (0, 1, 2):
            raise ValueError(f"track_level must be 0, 1 or 2, got {self.track_level}")
        if len(self.icp_iterations) != 3 or min(self.icp_iterations) < 0:
            raise ValueError(f"icp_iterations must be 3 counts (coarse to fine), "
                             f"got {self.icp_iterations}")
