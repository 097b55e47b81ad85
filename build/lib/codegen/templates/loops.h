/* ${plant}: the library's layout contract and its whole-run loops (generated; do not edit).
   Every vector is a concatenation of named blocks; ${PREFIX}_<VARIANT>_<VECTOR>_<BLOCK>
   is a block's offset and ..._LEN its length. */
#ifndef ${PREFIX}_LOOPS_H
#define ${PREFIX}_LOOPS_H

/* status of a run (info[1] of run_*) */
enum ${plant}_status {
${status}
};

${layout}
${prototypes}
#endif
