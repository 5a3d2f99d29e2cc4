"""Tests of `taichi_ads.files`."""
