"""Markdown tables for reports and benchmark printouts: one header row, one row per record."""


def table(header: list[str], rows: list[list]) -> str:
    """A GitHub markdown table; cells are written with str() (format them first)."""
    line = lambda cells: "| " + " | ".join(map(str, cells)) + " |"  # noqa: E731
    return "\n".join([line(header), "|" + "---|" * len(header), *map(line, rows)])
