"""The README's quick-start example runs as written."""

from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_quick_start_runs(capsys):
    text = README.read_text()
    start = text.index("```python\n") + len("```python\n")
    code = text[start:text.index("```", start)]
    exec(compile(code, f"{README}: quick start", "exec"), {})
    assert capsys.readouterr().out.startswith("4\n")  # the room's four corners
