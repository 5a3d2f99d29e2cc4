"""Tests of `taichi_ads.run`."""
