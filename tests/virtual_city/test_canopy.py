"""Dappled shadows of foliage out of view on the ground (``data.canopy_shadow_fraction``,
:class:`~fcndepth.virtual_city.render.CanopyShadows`); its keys: test_neutral_options.py."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from fcndepth.errors import ConfigError
from fcndepth.virtual_city import classes as C
from fcndepth.virtual_city.config import GeneratorConfig
from fcndepth.virtual_city.render import CanopyShadows
from fcndepth.virtual_city.sequence import make_renderer, plan_sequence

from .helpers import LIGHT, kitti_k, level_pose, renderer, scene

GROUND = torch.tensor([C.GROUND, C.ROAD, C.SIDEWALK])


def _grid(step_m: float = 0.25, n: int = 400) -> tuple[torch.Tensor, torch.Tensor]:
    y, x = torch.meshgrid(torch.arange(n) * step_m + 3.1, torch.arange(n) * step_m - 7.3, indexing="ij")
    return x.reshape(-1), y.reshape(-1)


class TestCanopyShadows:
    @pytest.mark.parametrize("coverage", [0.15, 0.3, 0.5])
    def test_share_in_shadow_is_the_coverage(self, coverage):
        # The threshold comes from random samples of the lattice; a regular 100 m grid elsewhere agrees with it.
        canopy = CanopyShadows(coverage=coverage, leaf_m=0.8, patch_m=6.0, seed=11)
        x, y = _grid()
        shade = canopy.shadow(x, y, torch.full_like(x, 0.01))
        assert float((shade > 0.5).float().mean()) == pytest.approx(coverage, abs=0.06)
        assert float(shade.min()) == 0.0 and float(shade.max()) == 1.0

    def test_distant_leaves_fade_instead_of_shimmering(self):
        # Half a leaf apart, the shadow changes much less where a pixel covers several leaves than where it covers
        # a fraction of one.
        canopy = CanopyShadows(coverage=0.35, leaf_m=0.6, patch_m=8.0, seed=4)
        x, y = _grid()
        step = lambda fp: float((canopy.shadow(x + 0.3, y, torch.full_like(x, fp))  # noqa: E731
                                 - canopy.shadow(x, y, torch.full_like(x, fp))).abs().mean())
        assert step(3.0) < 0.5 * step(0.01)

    def test_bad_shapes_name_the_field(self):
        with pytest.raises(ConfigError, match="coverage"):
            CanopyShadows(coverage=1.0, leaf_m=0.8, patch_m=6.0, seed=0)
        with pytest.raises(ConfigError, match="leaf_m"):
            CanopyShadows(coverage=0.3, leaf_m=0.0, patch_m=6.0, seed=0)
        with pytest.raises(ConfigError, match="canopy_shadow_fraction"):
            GeneratorConfig(canopy_shadow_fraction=1.5)

    def test_render_takes_the_sun_off_the_ground_only(self):
        # A car 9 m ahead, no cast shadows: the canopy changes no depth, class, object or sky pixel; the ground
        # is never brighter, and where the canopy is dense it keeps exactly the ambient share of a flat surface,
        # ambient / (ambient + sun · sun_z) per channel (shading.shade with n = up, from LIGHT by hand).
        world = scene(lambda prims: prims.box((9.0, -1.5, 0.6), (2.2, 0.9, 0.35), C.CAR, 0, (0.7, 0.1, 0.1)))
        plain, dappled = renderer(world, 96, 320), renderer(world, 96, 320)
        dappled.canopy = CanopyShadows(coverage=0.45, leaf_m=0.7, patch_m=5.0, seed=2)
        K, T = kitti_k(96, 320), level_pose()
        a, b = plain.render(K, T), dappled.render(K, T)
        assert torch.equal(a.depth, b.depth) and torch.equal(a.class_id, b.class_id)
        ground = torch.isin(a.class_id, GROUND)
        assert torch.equal(a.rgb[~ground], b.rgb[~ground])
        unclipped = ground & (a.rgb.amax(-1) < 0.99)
        ratio = (b.rgb[unclipped] / a.rgb[unclipped].clamp_min(1e-6)).double().numpy()
        amb, sun = np.array(LIGHT.ambient_rgb), np.array(LIGHT.sun_rgb)
        floor = amb / (amb + sun * LIGHT.sun_dir[2])
        assert (ratio <= 1 + 1e-5).all() and (ratio >= floor - 1e-4).all()
        full = np.abs(ratio - floor).max(1) < 1e-3
        assert 0.1 < full.mean() < 0.6 and (ratio.max(1) > 1 - 1e-5).mean() > 0.2


class TestCanopyDraw:
    CFG = GeneratorConfig(height=16, width=48, sequences={"train": 40}, drone_fraction=0.0, world={"size_m": 200.0})

    def test_drawn_per_sequence_without_changing_the_other_draws(self):
        plans = [plan_sequence(replace(self.CFG, canopy_shadow_fraction=0.5), "train", i) for i in range(40)]
        bare = [plan_sequence(self.CFG, "train", i) for i in range(40)]
        drawn = [p.canopy for p in plans if p.canopy is not None]
        assert 10 <= len(drawn) <= 30 and all(p.canopy is None for p in bare)
        for p, q in zip(plans, bare):
            assert p.world.seed == q.world.seed and p.lighting == q.lighting and np.array_equal(p.K, q.K)
            assert p.effects == q.effects
        assert all(0.15 <= c.coverage <= 0.5 and 0.4 <= c.leaf_m <= 1.2 and 4.0 <= c.patch_m <= 12.0 for c in drawn)
        again = plan_sequence(replace(self.CFG, canopy_shadow_fraction=0.5), "train", 3).canopy
        assert again == plans[3].canopy

    def test_metadata_and_renderer_carry_it(self):
        cfg = replace(self.CFG, canopy_shadow_fraction=1.0)
        plan = plan_sequence(cfg, "train", 0)
        assert make_renderer(cfg, plan).canopy is plan.canopy is not None
        assert plan.metadata(cfg)["canopy"] == plan.canopy.to_dict()
        assert "canopy" not in plan_sequence(self.CFG, "train", 0).metadata(self.CFG)
