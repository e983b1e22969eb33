# expect: <top level>
- name: bad
- duration: 1.0
