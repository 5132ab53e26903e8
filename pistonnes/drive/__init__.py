"""The engine's drive of the piston per operating point, tabulated on the time step:
crank kinematics (``kinematics``), gas pressure (``pressure``), crank speed over the
cycle (``crank_speed``), the crank-angle grid (``angle_grid``) and the tables the
kernels read (``tables``), computed with +, -, *, / only where the bits must not depend
on the host (``exact_math``). SI units. May import: pistonnes.errors, model, config
(docs/architecture.md)."""
