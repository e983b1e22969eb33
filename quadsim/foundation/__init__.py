"""Foundation: what every layer above uses and nothing of quadsim's own below it.

Errors that name the field to fix (:mod:`.errors`), the one reader of user files
(:mod:`.files`), safe writing and folder locks (:mod:`.storage`), the ``@jit`` decorator
(:mod:`.jit`), the array pool (:mod:`.allocator`), seeded random streams (:mod:`.streams`),
the arithmetic grammar of rules and objectives (:mod:`.expressions`) and the schema's
building blocks (:mod:`.fields`).
"""
