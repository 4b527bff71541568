"""Robot models cfjax ships, each in its folder with its licence (``leap_hand``: MuJoCo Menagerie's LEAP hand, MIT)."""
