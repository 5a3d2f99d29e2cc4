"""Tests of `taichi_ads.sim`."""
