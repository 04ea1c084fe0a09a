"""The ``outcome`` command line: running stages, inspecting artefacts, labelling modes, predicting."""
