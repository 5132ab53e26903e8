"""The robust-design study (docs/robust_design.md): pistonnes robust-study. Part of pistonnes.studies;
it uses the reproduction's studies and verdicts and the optimiser; may import every
layer below pistonnes.studies (docs/architecture.md)."""
