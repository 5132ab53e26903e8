"""The reproduction report: the seed's study rerun with error bars, its claims checked,
and the questions it left open answered (docs/reproduction.md). Part of pistonnes.studies: may import every layer below it
(docs/architecture.md)."""
