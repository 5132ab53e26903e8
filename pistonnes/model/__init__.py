"""What a design is, as every layer above names it: the table of per-cycle metrics
(``metrics``: one entry each, from which every list of them is derived), the
per-design layout of parameters, metrics, per-cycle series and statistics columns
(``layout``: one pendulum, n pendulums, the 2-DOF baseline), the registries of the
contact laws (``contacts``) and absorber types (``absorbers``) a model is made of, with
their parameters (``parameters``: name, unit, and for a config key its default, meaning
and checks), and the names and units they are displayed with (``display``). Numbers
only, no physics code. May import: pistonnes.errors (docs/architecture.md)."""
