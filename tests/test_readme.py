"""Every ```python block of the README runs as written, in order, in one namespace."""

import pathlib
import re

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def _blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_python_blocks_run_as_written():
    blocks = _blocks()
    assert len(blocks) >= 3, "the README lost its examples"
    ns = {"__name__": "readme"}
    for i, code in enumerate(blocks):
        try:
            exec(compile(code, f"README.md block {i}", "exec"), ns)
        except Exception as e:  # name the block, keep the traceback
            raise AssertionError(f"README python block {i} failed: {type(e).__name__}: {e}\n{code}") from e
    assert ns["z"].shape == (13,) and ns["rgb"].shape == (64, 64, 3)


def test_readme_states_what_the_render_matches():
    text = README.read_text()
    assert "get_frame(highlight=False)" in text  # not minigrid's default render(), which shades the view
    assert "pixel-identical render," not in text
