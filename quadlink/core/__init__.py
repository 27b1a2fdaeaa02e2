"""Parameters, model, mixer, frames, state: the physics and conventions everything else shares."""
