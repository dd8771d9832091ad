"""The HTML writer without a browser: the array encoding, the page's size and data, the
`simulate --html` and `view` commands and their exit statuses, escaping, argument checks.
(`tests/test_browser.py` loads the pages in Chromium.)"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from test_cli import OVERFLOW  # a scene whose prefix solve overflows

from jaxrod.io import read_npz
from jaxrod.render import HtmlPage, decode_array, encode_array, write_sweep_html


def page_data(text: str) -> dict:
    m = re.search(r'<script type="application/json" id="jaxrod-data">(.*?)</script>', text, re.S)
    assert m, "no embedded data"
    return json.loads(m.group(1).replace("<\\/", "</"))


def rod_block(text: str) -> dict:
    blocks = page_data(text)["blocks"]
    return next(b for b in blocks.values() if b["kind"] == "rod")


def main(capsys, *args):
    import jaxrod_cli

    code = jaxrod_cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_quantised_arrays_come_back_within_half_a_step():
    rng = np.random.default_rng(1)
    s = np.linspace(0.0, 2.0, 301)
    x = np.sin(3 * s)[None, :] * rng.uniform(0.5, 2.0, (7, 1)) + 0.01 * rng.normal(size=(7, 301))
    x[2, 5], x[4, 0], x[6, -1] = np.nan, np.inf, -np.inf
    spec = encode_array(x, quantum=1e-3)
    assert spec["enc"] == "q16"
    back = decode_array(spec)
    bad = ~np.isfinite(x)
    np.testing.assert_array_equal(np.isnan(back), bad)  # NaN and inf both become NaN
    finite_range = np.ptp(x[~bad])
    assert spec["step"] == pytest.approx(finite_range / 65534)
    assert np.max(np.abs(back[~bad] - x[~bad])) <= spec["step"] / 2 * (1 + 1e-9)


def test_second_differences_are_exact_modulo_2_16():
    """A random walk over the whole 16-bit range: every difference wraps around."""
    rng = np.random.default_rng(2)
    q = rng.integers(0, 65535, (3, 500)).astype(float)  # codes 0 .. 65534
    q[:, 0], q[:, 1] = 0.0, 65534.0  # the extremes fix lo = 0 and step = 1
    spec = encode_array(q, quantum=1.0)
    assert spec["enc"] == "q16" and spec["step"] == 1.0
    np.testing.assert_array_equal(decode_array(spec), q)


def test_wide_ranges_fall_back_to_float32():
    x = np.array([0.0, 1e-3, 1e30])  # 16 bits cannot resolve 1e-3 next to 1e30
    spec = encode_array(x, quantum=1e-4)
    assert spec["enc"] == "f32"
    np.testing.assert_array_equal(decode_array(spec), x.astype(np.float32))


@pytest.fixture(scope="module")
def appendix_run():
    from jaxrod.pipeline import run_scene

    return run_scene("appendix")


def test_appendix_page_is_small_and_holds_the_run(tmp_path, appendix_run):
    from jaxrod.pipeline import write_html

    run = appendix_run
    assert run.result.r.shape == (368, 601, 2)
    path = write_html(tmp_path / "appendix.html", run)
    size = path.stat().st_size
    assert size <= 1_500_000, size
    text = path.read_text()
    assert "http://" not in text and "https://" not in text  # nothing fetched from anywhere
    block = rod_block(text)
    assert block["frames"] == 368 and block["points"] == 601 and block["status"] == "valid"
    a = block["arrays"]
    r = np.asarray(run.result.r)
    for key, want in (("x", r[..., 0]), ("y", r[..., 1])):
        got = decode_array(a[key])
        assert a[key]["step"] <= 1e-4 * 2.1  # the precision asked for: 1e-4 L
        assert np.max(np.abs(got - want)) <= a[key]["step"] / 2 * (1 + 1e-9)
    theta = decode_array(a["theta"])
    assert np.max(np.abs(theta - np.asarray(run.result.theta))) <= a["theta"]["step"] / 2 * 1.001
    np.testing.assert_allclose(decode_array(a["t"]), np.asarray(run.result.t), rtol=1e-7)


def test_simulate_html_and_view_of_the_saved_run(tmp_path, capsys):
    npz, first, second = tmp_path / "run.npz", tmp_path / "a.html", tmp_path / "b.html"
    args = ["--points", "40", "--frames", "10", "--compare", "constant-radius", "--no-progress"]
    code, out, err = main(capsys, "simulate", "fig5.4", *args, "--out", npz, "--html", first)
    assert code == 0, err
    assert f"wrote {first}" in out
    code, out, err = main(capsys, "view", npz, "--html", second)
    assert code == 0, err
    saved = read_npz(npz)
    for page in (first, second):
        text = page.read_text()
        assert 'data-status="valid"' in text and "fig5.4" in text
        a = rod_block(text)["arrays"]
        np.testing.assert_allclose(
            decode_array(a["x"]), saved["r"][..., 0], atol=a["x"]["step"] / 2 * 1.001
        )
        assert "compare_x" in a and "density" in a  # Figure 5.4: density varies, a comparison
        assert "theta" in a and "kappa" in a
    # the same run gives the same page data whether simulated or read back
    assert (
        rod_block(first.read_text())["arrays"]["x"] == rod_block(second.read_text())["arrays"]["x"]
    )


def test_view_of_an_invalid_run_exits_3_unless_allowed(tmp_path, capsys):
    scene, npz, page = tmp_path / "overflow.toml", tmp_path / "bad.npz", tmp_path / "bad.html"
    scene.write_text(OVERFLOW)
    code, _, _ = main(capsys, "simulate", scene, "--html", page)
    assert code == 3 and not page.exists()  # simulate writes nothing of an invalid result
    code, _, _ = main(capsys, "simulate", scene, "--out", npz, "--allow-invalid")
    assert code == 0
    code, _, err = main(capsys, "view", npz, "--html", page)
    assert code == 3 and "invalid" in err and not page.exists()
    code, _, err = main(capsys, "view", npz, "--html", page, "--allow-invalid")
    assert code == 0 and "INVALID" in err
    text = page.read_text()
    assert 'data-status="invalid"' in text and rod_block(text)["status"] == "invalid"


def test_view_bad_input_exits_2(tmp_path, capsys):
    code, _, err = main(capsys, "view", tmp_path / "missing.npz", "--html", tmp_path / "x.html")
    assert code == 2 and "no such file" in err
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    code, _, err = main(capsys, "view", other, "--html", tmp_path / "x.html")
    assert code == 2 and "not a jaxrod run file" in err
    text = tmp_path / "text.npz"
    text.write_text("hello")
    code, _, err = main(capsys, "view", text, "--html", tmp_path / "x.html")
    assert code == 2 and str(text) in err
    assert not (tmp_path / "x.html").exists()


def test_text_is_escaped_and_data_cannot_close_its_script():
    page = HtmlPage("<script>alert(1)</script>")
    page.paragraph("a < b & c")
    page.plot([{"x": [0, 1], "y": [1, 2], "label": "</script><b>x"}])
    text = page.html()
    assert "<script>alert(1)" not in text and "&lt;script&gt;alert(1)" in text
    assert "a &lt; b &amp; c" in text
    data = text.split('id="jaxrod-data">', 1)[1].split("</script>", 1)[0]
    assert page_data(text)["blocks"]["b0"]["series"][0]["label"] == "</script><b>x"
    assert "</" not in data


def test_sweep_writer_checks_its_arrays(tmp_path):
    axes = [("E", [1.0, 2.0]), ("P", [1.0, 2.0, 3.0])]
    good = {"tip distance": np.ones((2, 3))}
    with pytest.raises(ValueError, match=r"`variables\['tip distance'\]` must have shape \(2, 3\)"):
        write_sweep_html(
            tmp_path / "s.html", axes, {"tip distance": np.ones((3, 2))}, np.ones((2, 3))
        )
    with pytest.raises(ValueError, match="`valid` must have shape"):
        write_sweep_html(tmp_path / "s.html", axes, good, np.ones(6))
    with pytest.raises(ValueError, match="`tip_paths` must have shape"):
        write_sweep_html(
            tmp_path / "s.html", axes, good, np.ones((2, 3)), tip_paths=np.ones((2, 3, 5))
        )
    with pytest.raises(ValueError, match="`axes` must be two"):
        write_sweep_html(tmp_path / "s.html", axes[:1], good, np.ones((2, 3)))
    assert not (tmp_path / "s.html").exists()
