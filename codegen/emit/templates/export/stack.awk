# Worst-case stack depth of a function along its call tree, from gcc's -fcallgraph-info=su
# files (*.ci): a node's own frame plus the deepest of its callees. Functions without a
# frame record (libgcc's soft-float helpers, libm) count 0 and are listed.
# usage: awk -v roots="f g" -f stack.awk *.ci
/^node:/ {
  t = $0; sub(/.*title: "/, "", t); sub(/".*/, "", t)
  if (match($0, /[0-9]+ bytes/)) { frame[t] = substr($0, RSTART, RLENGTH - 6) + 0 }
  else if (!(t in frame)) { ext[t] = 1 }
}
/^edge:/ {
  s = $0; sub(/.*sourcename: "/, "", s); sub(/".*/, "", s)
  d = $0; sub(/.*targetname: "/, "", d); sub(/".*/, "", d)
  key = s SUBSEP d
  if (!(key in seen)) { seen[key] = 1; n[s]++; callee[s, n[s]] = d }
}
function depth(f,    i, best, c) {
  if (f in memo) return memo[f]
  if (f in busy) { recursive = recursive " " f; return 0 }
  busy[f] = 1; best = 0
  for (i = 1; i <= n[f]; i++) { c = depth(callee[f, i]); if (c > best) best = c }
  delete busy[f]
  memo[f] = (f in frame ? frame[f] : 0) + best
  return memo[f]
}
END {
  k = split(roots, r, " ")
  for (i = 1; i <= k; i++) printf "stack of %s: %d bytes\n", r[i], depth(r[i])
  m = ""
  for (f in ext) if (!(f in frame)) m = m " " f
  if (m != "") printf "  (no frame record, counted 0:%s)\n", m
  if (recursive != "") printf "  recursion at:%s\n", recursive
}
