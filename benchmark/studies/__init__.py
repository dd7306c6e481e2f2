"""Studies: one-off measurements behind the protocol's and the methods' settings, run by hand and published under
``results/`` with a page in docs/studies/. Each study is one module (its computation) with its command in
`commands`; they run the pipeline's runs and read its files, and nothing in the pipeline imports them."""
