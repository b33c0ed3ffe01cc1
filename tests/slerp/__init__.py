"""Tests of the slerp package."""
