"""Deployment of trained controllers outside the package (docs/deploy.md).

:mod:`auvpf.deploy.onnx_export` writes a policy as an ONNX graph that maps the
raw measurements to the applied torques (``auvpf export``); it needs the
optional extra ``onnx`` (``pip install "auvpf[onnx]"``).
"""
