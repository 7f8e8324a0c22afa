"""Built-in slam plugins: odometry (dead reckoning), particle_filter (GMapping-style RBPF), ekf, graph."""

from covplan import hookimpl


@hookimpl
def covplan_register(registry):
    from covplan_plugins.slam.odometry import OdometrySlam

    registry.add("slam", OdometrySlam)
    try:
        from covplan_plugins.slam.particle_filter import ParticleFilterSlam
    except ImportError:  # pragma: no cover - while under construction
        ParticleFilterSlam = None
    if ParticleFilterSlam is not None:
        registry.add("slam", ParticleFilterSlam)
    try:
        from covplan_plugins.slam.ekf import EkfSlam
    except ImportError:  # pragma: no cover
        EkfSlam = None
    if EkfSlam is not None:
        registry.add("slam", EkfSlam)
    from covplan_plugins.slam.graph import GraphSlam

    registry.add("slam", GraphSlam)
