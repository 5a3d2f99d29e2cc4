"""Tests of `taichi_ads.scenario`."""
