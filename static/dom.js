// Small DOM helpers that touch the page only on a change: an unchanged text or flag still
// costs a style, layout and paint pass in the browser, 20 times a second for the readouts.

/** Set an element's text only when it differs from what it shows. */
export function setText(element, text) {
  if (element.textContent !== text) element.textContent = text;
}

/** Set `hidden` only when it changes. */
export function setHidden(element, hidden) {
  if (element.hidden !== hidden) element.hidden = hidden;
}
