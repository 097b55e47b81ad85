"""Stage 3, the URDF path: a checked URDF arm in, its rigid-body terms out as recursive CasADi
functions (passivity RNEA, base parameters by pivoted QR), entering the SymPy programs of
the derivation as opaque entries next to the rotors and springs of the energy path."""
