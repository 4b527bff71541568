"""The MuJoCo side: ``scene`` (the MJCF generated from the values the model reads, and the
setup's constants), ``hand`` (the LEAP hand palm up with an object on its palm), ``scenes`` (a task's scene for
its robot), ``queries`` (contacts from MuJoCo and MJX), ``plant`` (MuJoCo and MJX as the
plant), ``render`` (offscreen frames and videos)."""
