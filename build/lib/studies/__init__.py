"""Studies built on the runtime: the headline job, the thesis's experiment catalog and its
report, LQR starting gains. They import the runtime; the runtime never imports them."""
