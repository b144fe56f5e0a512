"""Controllers as plug-ins: the registry (names, entry points, ``module:Class`` specs,
identity), the passive checker and the conformance checks (docs/controllers.md)."""
