"""A frozen dataclass that is also a JAX pytree (MJX style)."""

import dataclasses

import jax


def static(default=dataclasses.MISSING):
    """A field that is part of the pytree's structure (hashable, not traced)."""
    return dataclasses.field(default=default, metadata={"static": True})


def pytree_dataclass(cls):
    """Make ``cls`` a frozen dataclass registered as a pytree.

    Fields made with :func:`static` are metadata; all others are leaves.
    """
    cls = dataclasses.dataclass(frozen=True)(cls)
    fields = dataclasses.fields(cls)
    meta = [f.name for f in fields if f.metadata.get("static")]
    data = [f.name for f in fields if not f.metadata.get("static")]
    jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=meta)
    cls.replace = lambda self, **kw: dataclasses.replace(self, **kw)
    return cls
