"""Example inference methods for the granular force-inference harness (see README.md)."""
