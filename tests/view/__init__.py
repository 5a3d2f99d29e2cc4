"""Tests of `taichi_ads.view`."""
