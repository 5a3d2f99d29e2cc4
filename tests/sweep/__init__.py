"""Tests of `taichi_ads.sweep`."""
