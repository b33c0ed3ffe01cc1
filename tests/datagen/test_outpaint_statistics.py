"""Statistics of the procedural backgrounds: the drawn shares follow the config, the pooled textures
differ per use, and the pyramid-built 1/f noise keeps its spectrum."""
from __future__ import annotations

import numpy as np
import pytest

from datagen.outpaint.procedural import TEXTURED, ProceduralOutpaint, _pool_window, _texture_tile, texture_pool_size
from datagen.render.textures import pink_noise

S = 1024
SEEDS = range(400)
PROMPT = {"background": "a table", "style": ""}  # names no surface and no distractor: all drawn


def _params(cfg: dict, seeds: range = SEEDS) -> list[dict]:
    backend = ProceduralOutpaint({"outpaint": cfg})
    return [backend.scene_params(S, None, PROMPT, seed) for seed in seeds]


@pytest.mark.parametrize("prob", [0.0, 0.3, 0.6, 1.0])
def test_textured_tables_walls_and_distractors_follow_texture_prob(prob: float) -> None:
    params = _params({"texture_prob": prob})
    tables = np.mean([p["texture"] is not None for p in params])
    walls = [p["wall_texture"] is not None for p in params if p["wall"]]
    kinds = [d for p in params for d in p["distractors"] if d["kind"] in TEXTURED]
    boxes = [d["texture"] is not None for d in kinds]
    assert len(walls) > 60 and len(boxes) > 300
    # binomial: 4 standard errors of n >= 60 draws is at most 0.26; the table share has n = 400
    assert abs(tables - prob) <= 4 * np.sqrt(prob * (1 - prob) / len(params)) + 1e-9
    assert abs(np.mean(walls) - prob) <= 4 * np.sqrt(prob * (1 - prob) / len(walls)) + 1e-9
    assert abs(np.mean(boxes) - prob) <= 4 * np.sqrt(prob * (1 - prob) / len(boxes)) + 1e-9
    assert not any(d["texture"] for p in params for d in p["distractors"] if d["kind"] not in TEXTURED)


@pytest.mark.parametrize("lo, hi", [(1, 6), (0, 2), (4, 4)])
def test_distractor_count_stays_in_its_range_and_covers_it(lo: int, hi: int) -> None:
    counts = [len(p["distractors"]) for p in _params({"distractors": [lo, hi]}, range(200))]
    assert min(counts) >= lo and max(counts) <= hi
    assert set(counts) == set(range(lo, hi + 1))  # an empty canvas leaves room for every drawn count
    assert abs(np.mean(counts) - (lo + hi) / 2) < 0.1 * (hi - lo) + 0.05


def test_pooled_texture_windows_differ_per_use_and_stay_in_the_tile() -> None:
    params = _params({"texture_prob": 1.0}, range(300))
    picks = [d["texture"] for p in params for d in p["distractors"] if d["texture"]]
    picks += [p["wall_texture"] for p in params if p["wall_texture"]]
    assert {pick["turn"] for pick in picks} == set(range(8))
    assert len({tuple(pick["channels"]) for pick in picks}) == 6
    assert texture_pool_size(512) == 16  # at the default work side
    assert len({pick["variant"] % 16 for pick in picks}) == 16  # every pooled texture is used
    n = 64
    windows = [_pool_window(pick, n, (24, 40)) for pick in picks[:40]]
    assert all(w.shape == (24, 40, 3) and w.dtype == np.float32 and 0 <= w.min() <= w.max() <= 1 for w in windows)
    assert len({w.tobytes() for w in windows}) == len(windows)  # same pool, a different window each use
    # a window is a turned, channel-permuted piece of its tile: the same multiset of pixel values
    pick = dict(picks[0], u=0.0, v=0.0)
    full = np.round(_pool_window(pick, n, (n, n)) * 255).astype(np.uint8)
    tile = _texture_tile(n, pick["variant"] % texture_pool_size(n))[..., pick["channels"]]
    assert np.array_equal(np.sort(full.reshape(-1, 3), axis=0), np.sort(tile.reshape(-1, 3), axis=0))


def _spectrum_slope(noise: np.ndarray) -> float:
    """Slope of log power against log frequency, radially averaged over the mid band."""
    n = noise.shape[0]
    power = np.abs(np.fft.fft2(noise)) ** 2
    radius = np.hypot(np.fft.fftfreq(n)[:, None], np.fft.fftfreq(n)[None, :])
    edges = np.geomspace(4 / n, 0.25, 9)
    band_power = [power[(radius >= a) & (radius < b)].mean() for a, b in zip(edges[:-1], edges[1:], strict=True)]
    return float(np.polyfit(np.log(np.sqrt(edges[:-1] * edges[1:])), np.log(band_power), 1)[0])


def test_pink_noise_is_zero_mean_unit_std_with_a_falling_spectrum() -> None:
    slopes = {}
    for beta in (0.6, 1.4):
        noise = [pink_noise(np.random.default_rng(seed), (256, 256), beta=beta) for seed in range(4)]
        assert all(x.dtype == np.float32 and x.shape == (256, 256) for x in noise)
        assert all(abs(float(x.mean())) < 1e-4 and abs(float(x.std()) - 1) < 1e-3 for x in noise)
        slopes[beta] = np.mean([_spectrum_slope(x) for x in noise])
        # value noise: the 1/f octaves under the bicubic roll-off (measured -3.0 to -3.3 at 256 and 512 px)
        assert -3.6 < slopes[beta] < -2.6
    # the coarse octaves (drawn at reduced resolution) carry more of the power as beta grows
    radius = np.hypot(np.fft.fftfreq(256)[:, None], np.fft.fftfreq(256)[None, :])

    def low_share(beta: float) -> float:
        powers = [np.abs(np.fft.fft2(pink_noise(np.random.default_rng(seed), (256, 256), beta=beta))) ** 2 for seed in range(4)]
        return float(np.mean([p[(radius > 0) & (radius < 8 / 256)].sum() / p.sum() for p in powers]))

    assert low_share(1.4) > low_share(0.6) + 0.02  # measured 0.97 vs 0.92
