"""Task programs: offline tool-pose programs written against the panel CAD (no simulator)."""
