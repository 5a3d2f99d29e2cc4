"""Tests of `taichi_ads.analysis`."""
