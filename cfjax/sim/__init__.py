"""The MuJoCo side: ``scene`` (the MJCF generated from the values the model reads, and the
setup's constants), ``queries`` (contacts from MuJoCo and MJX), ``plant`` (MuJoCo and MJX as the
plant), ``render`` (offscreen frames and videos)."""
