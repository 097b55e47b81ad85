"""Numerical limits shared by the generator and the runtime (no SymPy, no CasADi)."""

# det(H_ll) / prod(diag H_ll) at or below this: the model's link inertia matrix is singular
SINGULAR_REL_DET = 1e-9

# Upper bounds on every count a user gives (docs: the plant-file and run references). A value
# beyond one is refused at once, naming it, before anything is built or run.
MAX_SUBSTEPS = 10_000          # MuJoCo (or model-plant) substeps per controller sample
MAX_FPS = 240.0                # frames per second of a video
MAX_FRAMES = 20_000            # frames of one video (13 minutes at 25 fps)
MAX_VIDEO_SIDE = 4096          # [px] width or height of a video
MAX_CSV_ROWS = 100_000         # rows of a CSV read (waypoints, samples)
MAX_MJCF_BODIES = 1_000        # bodies of an MJCF file, its <replicate> copies counted
MAX_MJCF_BYTES = 16 << 20      # size of an MJCF file and the files it includes
MAX_WAYPOINT = 1e6             # [rad or m] magnitude of a waypoint coordinate
MAX_PATH_SECONDS = 1e6         # [s] duration of a constructed path


def check_substeps(m, where: str = "plant_substeps") -> int:
    """A substep count (the model plant's or MuJoCo's): a whole number from 1 to MAX_SUBSTEPS,
    else one ConfigError line naming ``where``."""
    import numbers
    from codegen.errors import ConfigError
    if isinstance(m, bool) or not isinstance(m, numbers.Integral) or not 1 <= m <= MAX_SUBSTEPS:
        raise ConfigError(f"{where}: a whole number from 1 to {MAX_SUBSTEPS}, got {m!r}")
    return int(m)
