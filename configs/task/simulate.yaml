# Run one scene and measure it.
name: simulate
