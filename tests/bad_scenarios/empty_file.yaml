# expect: <top level>
