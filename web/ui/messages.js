// Core messages in the app's words. The core (and both command lines) name options by
// their flags ("lower --max-cells to 9000000"); the page names the parameter fields
// instead ("lower “max-cells” (Parameters) to 9000000").

/**
 * Replaces every `--flag` that is an option of `table` (mesher.optionTable()) with the name
 * of its field in the parameters form. Other text is unchanged.
 * @param {string} message
 * @param {{name: string}[]} table
 * @returns {string}
 */
export function formWords(message, table) {
  const names = new Set((table || []).map((o) => o.name));
  return String(message).replace(/--([a-z][a-z-]*[a-z])/g, (whole, name) =>
    (names.has(name) ? `“${name}” (Parameters)` : whole));
}
