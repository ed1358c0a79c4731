"""A virtual static lab for any serial arm described by a URDF (``calbench lab``).

Modules: :mod:`~bench.lab.urdf_chain` (the lab's own URDF chain reading and
numpy forward kinematics), :mod:`~bench.lab.perturb` (the true robot, stated
spreads), :mod:`~bench.lab.instruments` (tracker, mocap, CMA noise models),
:mod:`~bench.lab.truth` (MuJoCo's URDF compiler as the truth simulator),
:mod:`~bench.lab.reference` (an independent scipy least-squares fit of the
joint origins and offsets), :mod:`~bench.lab.run` (the experiment and its
folder).
"""

__all__: list[str] = []
