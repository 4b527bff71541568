"""The faces: ``cli`` (the ``cfjax`` command), ``view`` (the controller live in MuJoCo's viewer),
``plots`` (figures of results)."""
