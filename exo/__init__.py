"""Application code on top of cosim (the paper report). cosim never imports it."""
