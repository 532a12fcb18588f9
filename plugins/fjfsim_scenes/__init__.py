"""fjfsim's built-in scenes, registered through the same entry points a third-party package uses."""
