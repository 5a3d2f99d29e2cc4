"""Tests of `taichi_ads.ga`."""
