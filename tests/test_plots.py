import cv2
import numpy as np
import pytest

from caster_core import plots
from caster_core.errors import BadInputError
from caster_core.plots import PALETTE, bar_chart, cost_plot, line_chart, reference_plot, save_png
from caster_core.types import FeatureReference, OptHistory, Relation

LABELS = {"title": "chart", "x_label": "time [s]", "y_label": "value"}


def colour_mask(img, colour):
    return np.all(img == np.asarray(colour, np.uint8), axis=-1)


def non_white(img):
    return int(np.count_nonzero(np.any(img < 250, axis=-1)))


def history(best_cost, feasible=None):
    n = len(best_cost)
    feasible = np.linspace(0, 1, n) if feasible is None else feasible
    return OptHistory(best_cost=best_cost, best_violation=np.zeros(n), mean_cost=np.asarray(best_cost) * 2,
                      feasible_fraction=feasible, evaluations=np.arange(1, n + 1) * 16)


def test_line_chart_has_the_requested_size_and_draws_distinct_colours():
    x = np.linspace(0, 5, 121)
    img = line_chart([("rising", x, x), ("falling", x, 5 - x)], size=(640, 360), **LABELS)
    assert img.shape == (360, 640, 3) and img.dtype == np.uint8
    assert non_white(img) > 3000
    assert PALETTE[0] != PALETTE[1]
    first, second = colour_mask(img, PALETTE[0]), colour_mask(img, PALETTE[1])
    assert first.sum() > 300 and second.sum() > 300
    # the rising line ends top right, the falling one bottom right
    ys_first, ys_second = np.nonzero(first[:, 300:])[0], np.nonzero(second[:, 300:])[0]
    assert np.median(ys_first) < np.median(ys_second)


def test_nan_values_leave_a_gap_and_all_nan_series_do_not_crash():
    x = np.arange(100.0)
    y = np.sin(x / 10)
    y[40:60] = np.nan
    img = line_chart({"gappy": (x, y), "empty": (x, np.full(100, np.nan))}, **LABELS)
    columns = np.nonzero(colour_mask(img, PALETTE[0]).any(axis=0))[0]
    gaps = np.diff(columns)
    assert gaps.max() > 50  # 20 of 100 samples missing on a ~550 px wide axis
    only_nan = line_chart([("nothing", x, np.full(100, np.nan))], log_y=True, **LABELS)
    assert only_nan.shape == (450, 800, 3)
    non_positive = line_chart([("cost", x, x - 50)], log_y=True, **LABELS)
    assert colour_mask(non_positive, PALETTE[0]).sum() > 100


def test_bands_are_shaded_under_their_line():
    x = np.linspace(0, 1, 50)
    plain = line_chart([("mean", x, x)], **LABELS)
    banded = line_chart([("mean", x, x)], bands={"mean": (x, x - 0.2, x + 0.2)}, **LABELS)
    assert non_white(banded) > non_white(plain) + 5000
    assert colour_mask(banded, PALETTE[0]).sum() > 300  # the line stays on top


def test_log_axis_uses_round_tick_values():
    scale = plots._log_scale([np.array([0.02, 300.0])])
    assert scale.log and scale.labels == ("0.1", "1", "10", "100")
    linear = plots._linear_scale([np.array([-0.13, 0.27])])
    assert linear.labels == ("-0.2", "-0.1", "0.0", "0.1", "0.2", "0.3")


def test_bar_heights_are_proportional_to_values():
    values = [[0.25, 0.5, 1.0]]
    img = bar_chart(["task"], ["a", "b", "c"], values, title="success", y_label="rate")
    assert img.shape == (500, 1000, 3) and img.dtype == np.uint8
    heights = [int(colour_mask(img, PALETTE[i]).sum(axis=0).max()) for i in range(3)]
    assert heights[2] > 200
    for value, height in zip(values[0], heights):
        assert abs(height - value * heights[2]) <= 2


def test_bar_chart_fits_twelve_long_task_names_with_error_bars():
    rng = np.random.default_rng(0)
    tasks = [f"put_the_object_number_{i}_in_the_pan" for i in range(12)]
    values = rng.uniform(0, 1, (12, 3))
    values[2, 1] = np.nan
    img = bar_chart(tasks, ["Retarget", "Mimic", "CASTER"], values, rng.uniform(0, 0.1, (12, 3)),
                    title="success rate", y_label="success")
    assert img.shape == (500, 1000, 3)
    assert all(colour_mask(img, PALETTE[i]).sum() > 500 for i in range(3))
    plain = bar_chart(["a", "b"], ["m"], [[2.0], [-1.0]], title="not a rate", y_label="metres")
    assert colour_mask(plain, PALETTE[0]).sum() > 1000


def test_reference_plot_names_columns_and_draws_the_weight_band():
    T = 121
    times = np.arange(T) / 24
    reference = FeatureReference(reference=np.stack([np.sin(times), np.cos(times)], axis=1), weights=np.exp(-(times - 2.5) ** 2),
                                 relations=(Relation("block", "bowl"),), metadata={"columns": ["block-bowl.x", "block-bowl.z"]})
    img = reference_plot(reference, times, size=(700, 500))
    assert img.shape == (500, 700, 3) and img.dtype == np.uint8
    assert colour_mask(img, PALETTE[0]).sum() > 300 and colour_mask(img, PALETTE[1]).sum() > 300
    lower = img[300:]
    assert np.count_nonzero(np.all(np.abs(lower.astype(int) - 205) < 10, axis=-1)) > 5000  # the grey weight band
    unnamed = FeatureReference(reference=np.zeros((T, 3)), weights=np.ones(T), relations=(Relation("block"),))
    assert reference_plot(unnamed, times).shape == (600, 800, 3)
    with pytest.raises(BadInputError, match="times_s has 120 values but the reference has 121"):
        reference_plot(reference, times[:-1])


def test_cost_plot_draws_each_run_and_copes_with_infinite_costs():
    costs = 100 * np.exp(-np.arange(30) / 5) + 0.1
    early_inf = 30 * costs
    early_inf[:3] = np.inf
    img = cost_plot([history(costs), history(early_inf, np.linspace(1, 0, 30))], ["seed 0", "seed 1"], size=(640, 480))
    assert img.shape == (480, 640, 3)
    assert colour_mask(img, PALETTE[0]).sum() > 300 and colour_mask(img, PALETTE[1]).sum() > 300
    negative = cost_plot([history(np.linspace(1, -1, 10))], ["run"])
    assert negative.shape == (600, 800, 3)
    with pytest.raises(BadInputError, match="2 histories but 1 labels"):
        cost_plot([history(costs), history(costs)], ["only one"])


def test_save_png_round_trips_through_cv2(tmp_path):
    x = np.linspace(0, 1, 20)
    img = line_chart([("a", x, x)], size=(320, 200), **LABELS)
    path = save_png(tmp_path / "sub" / "chart.png", img)
    assert path == tmp_path / "sub" / "chart.png"
    back = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert back.shape == img.shape
    assert np.array_equal(back[:, :, ::-1], img)
    assert [p.name for p in path.parent.iterdir()] == ["chart.png"]
    with pytest.raises(BadInputError, match="uint8"):
        save_png(tmp_path / "bad.png", img.astype(np.float32))


def test_bad_input_raises_clear_errors():
    x = np.arange(5.0)
    with pytest.raises(BadInputError, match="series 'a': x has 5 values but y has 4"):
        line_chart([("a", x, x[:4])], **LABELS)
    with pytest.raises(BadInputError, match="band 'a': x, low and high"):
        line_chart([("a", x, x)], bands={"a": (x, x, x[:3])}, **LABELS)
    with pytest.raises(BadInputError, match="band 'b' names no series"):
        line_chart([("a", x, x)], bands={"b": (x, x, x)}, **LABELS)
    with pytest.raises(BadInputError, match="at least one series"):
        line_chart([], **LABELS)
    with pytest.raises(BadInputError, match="at least 200x120"):
        line_chart([("a", x, x)], size=(100, 50), **LABELS)
    with pytest.raises(BadInputError, match=r"values must be \(groups, series\) = \(2, 3\)"):
        bar_chart(["t1", "t2"], ["a", "b", "c"], np.zeros((3, 2)), title="t", y_label="y")
    with pytest.raises(BadInputError, match="errors must be"):
        bar_chart(["t1"], ["a"], [[0.5]], [[0.1, 0.2]], title="t", y_label="y")


def test_y_include_widens_the_axis_to_span_those_values():
    x = np.arange(10.0)
    flat = line_chart([("rate", x, np.full(10, 0.9))], **LABELS)
    spanned = line_chart([("rate", x, np.full(10, 0.9))], y_include=(0.0, 1.0), **LABELS)
    row = lambda img: np.median(np.nonzero(colour_mask(img, PALETTE[0]))[0])  # noqa: E731
    assert row(spanned) < row(flat) - 50  # 0.9 of 0..1 sits near the top, not mid-axis
