"""Stage 5, code generation: the derivation's programs in, a compiled library out: SymPy to
CasADi, RK4 and Dormand-Prince steps, every C file from the Jinja2 templates, the deployable
C, gcc, and meta.json with its fingerprint, installed atomically."""
