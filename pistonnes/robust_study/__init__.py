"""The robust-design study (docs/robust_design.md): pistonnes robust-study."""
