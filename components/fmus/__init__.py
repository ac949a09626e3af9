"""The FMI faces of the heading loop's models: one module per FMU (its variable table, how its
model is built from the parameters, one step), on the toolkit's ``ModelSlave``
(components/fmukit/). ``registry.py`` lists them; each FMU bundles only the modules its own module
imports, so an edit of one law rebuilds only the FMUs that use it (build_fmus.py)."""
