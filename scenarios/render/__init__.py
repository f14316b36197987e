"""What the world looks like: the four cameras, sensor profiles, the sensors (RGB, depth,
classes, BEV), the GL renderer, and the lot's top-view map and plots."""
